# A batch of transforms, as /tf and /tf_static carry them (ROS 2 Jazzy tf2_msgs/msg/TFMessage;
# the field list must stay exactly upstream's so the type hash matches real tf2 nodes).
geometry_msgs/TransformStamped[] transforms
