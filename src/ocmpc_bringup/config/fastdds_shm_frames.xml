<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS profile for ocmpc's graph: Kinect V2 frames (qhd 1.5 MB colour + 1 MB depth, hd 6 + 4 MB)
  between processes on one machine go through shared memory in one piece. Fast DDS's default
  shared-memory segment is 512 KB; larger samples fall back to a network transport, and there
  about one qhd frame in ten reached its subscribers only when the next frame was written
  (500 ms late at 2 Hz; measured in the demo graph). UDPv4 stays for discovery and other hosts.

  Used by `ros2 run ocmpc_bringup demo`, the launch file and the graph tests. On the real cell:
    export FASTRTPS_DEFAULT_PROFILES_FILE=$(ros2 pkg prefix ocmpc_bringup)/share/ocmpc_bringup/config/fastdds_shm_frames.xml
  in every shell that starts the Kinect driver or an ocmpc node (docs/real_cell.md).
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>ocmpc_shm</transport_id>
      <type>SHM</type>
      <!-- two hd frame pairs (colour + 16UC1 depth) per writer fit with room to spare -->
      <segment_size>33554432</segment_size>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>ocmpc_udp</transport_id>
      <type>UDPv4</type>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="ocmpc_participant" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>ocmpc_shm</transport_id>
        <transport_id>ocmpc_udp</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
