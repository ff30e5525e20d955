"""Browser teleop for hl-tasks: click pick and place on the camera image, the robot does the motion."""
