# ocmpc on the real cell (cell.launch.py): Sawyer + Kinect V2 (iai_kinect2, qhd).
#
# Every parameter of every node, with its description. Loaded first (--params-file); the launch
# files' and the demo's own options (seed, max_steps, ...) are passed after it and win. A section
# `/**/<node>` applies to that node in any namespace; `/**` to every node that declares the
# parameter (one push envelope, one table height, one pair of frames for the whole cell).
# Read at start-up: a `ros2 param set` of one while the node runs is refused with the reason,
# except the planner's samples / elites / iterations, which its next plan uses.
# Camera driver streams take QoS overrides here, e.g. for a best-effort driver:
#   /**/segmentation:
#     ros__parameters:
#       qos_overrides:
#         /camera/color/image_raw:
#           subscription:
#             reliability: best_effort
# (history, depth, reliability; on camera/color|depth/image_raw and camera_info, under the node's
# namespace and after remapping: the topic's full name).
# Checked against the nodes by tests/test_params_graph.py: every declared parameter is here, every
# name here is declared, and each node runs with these values.
#
# Set for your cell before the first run: the push envelope (workspace_*: the table's rectangle
# the finger may reach, in base), table_z, and base_frame / camera_frame if your TF tree names
# them otherwise. speed_ratio starts low (0.1): raise it once pushes run as planned.

/**:
  ros__parameters:
    # push envelope x_min (m, base); read at start
    workspace_x_min: 0.43
    # push envelope x_max (m, base); read at start
    workspace_x_max: 0.87
    # push envelope y_min (m, base); read at start
    workspace_y_min: -0.22
    # push envelope y_max (m, base); read at start
    workspace_y_max: 0.22
    # longest allowed push (m); read at start
    max_push_length_m: 0.05
    # no push may pass closer than this to a keep-out object's centre (m; its bounding radius +
    # the finger's + a margin); read at start
    keep_out_radius_m: 0.07
    # table top height in base (m)
    table_z: 0.0
    # the robot's base frame: pushes, objects and the camera pose are in it
    base_frame: base
    # the camera's optical frame on /tf_static; empty: the frame_id of each CameraInfo
    camera_frame: ''
    # no status for a push this long (s): each node that waits then goes on its own way (planner:
    # observe and replan; tracker: track from the next frame; recorders: drop the push)
    push_timeout_s: 30.0
    # torch intra-op threads of each node that runs a model (tracker, planner; 0: one per core)
    torch_threads: 1

/**/segmentation:
  ros__parameters:
    # how object pixels are found in camera frames: saturation, reference, depth, learned
    method: depth
    # how object pixels are found in goal images (no depth there): saturation, reference, learned
    goal_method: saturation
    # U-Net weights for method 'learned': a path stem or a name in share/ocmpc_perception/models
    segmentation_model: segmenter
    # PNG of the empty table (methods 'reference'); empty: none
    reference_image: ''
    # HSV saturation threshold
    saturation_min: 80
    # height above the table (m)
    height_min_m: 0.01
    # with depth: a component this high above the table is the robot (m; 0: off)
    height_max_m: 0.1
    # smallest object (px)
    min_area_px: 15
    # colour and depth frames this close in time are one frame
    sync_tolerance_s: 0.005
    # re-draw ocmpc/goal/match_image on frames this far apart (0: on goals only)
    match_image_period_s: 1.0
    # no frame this long: WARN on /diagnostics (a stalled camera)
    frame_timeout_s: 1.0

/**/tracker:
  ros__parameters:
    # correction weights: a path stem, or a name shipped in share/ocmpc_perception/models; empty:
    # no correction
    correction_model: correction
    # snap to a detection this close (px)
    gate_px: 10.0
    # also snap estimates to segmentation detections (off: prediction -> correction only, as
    # benchmarked; on: needed when nobody publishes predictions, e.g. the scripted pusher)
    associate: false
    # centres lie this high above the table
    object_height_m: 0.035
    # warn when an estimate is this far from its nearest detection (m)
    disagreement_warn_m: 0.02

/**/planner:
  ros__parameters:
    # forward-model weights: a path stem or a name shipped in share/ocmpc_planner/models
    forward_model: forward_in
    # CEM samples S
    samples: 200
    # CEM elites K
    elites: 10
    # CEM iterations tau
    iterations: 3
    # planning horizon H
    horizon: 5
    # share of the CEM's samples around the objects that are chained pushes (each starts where the
    # one before it ended)
    chain_fraction: 0.5
    # plans without progress before the wider search (0: never)
    stall_steps: 3
    # wider search: CEM samples
    stall_samples: 400
    # wider search: iterations
    stall_iterations: 5
    # cost weight lambda of features
    feature_weight: 100.0
    # 'all_steps' (distance summed over the horizon) or 'final' (the paper's H-th state only)
    horizon_cost: all_steps
    # done when the estimate has every object this close to its goal
    success_m: 0.01
    # push budget
    max_steps: 40
    # CEM seed
    seed: 0
    # torch device: cpu or cuda[:k]
    device: cpu
    # consecutive plans with non-finite model output before the episode ends as failed
    max_plan_failures: 5
    # when the estimate says done but a detection disagrees by more than success_m: keep_planning
    # or reinitialise (from the detections)
    on_disagreement: keep_planning
    # declare done only on a frame whose detections agree with the estimate
    done_needs_detections: true
    # objects the finger must not touch, as comma-separated indices in the goal's object order
    # (e.g. '1'; empty: none): no push passes within keep_out_radius_m of them; published on
    # /ocmpc/keep_out for the executors
    keep_out: ''
    # the objects whose goals count (cost and done), comma-separated indices; the others are
    # tools that may end anywhere (empty: all count)
    goal_objects: ''
    # plans keep this much more than keep_out_radius_m from a keep-out object's estimate (the
    # executors check its true place)
    keep_out_margin_m: 0.01
    # sampled strokes end where they would come within keep_out_radius_m + keep_out_margin_m of
    # a keep-out object's estimate (false: such samples are dropped)
    shorten_strokes: true
    # with goal_objects: weight of each tool's squared distance to the pose from which it would
    # push a goal object straight to its goal (0: off)
    tool_weight: 0.3
    # 'fast' (the forward model's rollout rearranged, same outputs) or 'eager' (the model as
    # trained: the reference)
    rollout: fast
    # torch.compile the fast rollout on a background thread from the first plan on (~1.5 min on a
    # 2-core CPU); plans run eager until it is ready, then compiled (same pushes); stays eager
    # where it cannot compile
    compile: true
    # push only once this many subscriptions matched ocmpc/push: the executor, plus one per
    # recorder or monitor that must see every push (0: no wait)
    push_subscribers: 1

/**/push_executor:
  ros__parameters:
    # configure and activate at start (and so after a respawn); false: wait for a lifecycle
    # manager
    autostart: true
    # the full name of the one node that may publish pushes (e.g. /planner); while another
    # does, pushes are rejected; '': whichever one node publishes
    planner: ''
    # share of the joint velocity limits
    speed_ratio: 0.1
    # parked when every joint is this close
    arrival_tolerance_rad: 0.01
    # time beyond the trajectory's own before giving up
    timeout_margin_s: 5.0
    # joint states older than this are stale
    stale_s: 0.5
    # controller_interface action: how far a joint may stray from its path before the controller
    # aborts the push
    path_tolerance_rad: 0.05
    # the ros2_control trajectory controller: its <controller>/joint_trajectory topic and
    # <controller>/follow_joint_trajectory action (a relative name resolves in the node's
    # namespace)
    controller: /joint_trajectory_controller
    # action: FollowJointTrajectory (the controller's result decides); topic: the controller's
    # JointTrajectory topic (joint states decide)
    controller_interface: action
    # refuse pushes whose start lies on an object in the latest depth frame
    start_check: true
    # finger footprint (m)
    start_check_radius_m: 0.015
    # points this high above the table are objects (m)
    start_check_height_m: 0.015
    # an older depth frame cannot check a start (s)
    depth_max_age_s: 2.0
