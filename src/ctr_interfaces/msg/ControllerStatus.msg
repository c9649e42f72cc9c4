# State of a tip-position controller after its last control step.

# Time of the control step; frame_id names the frame of goal and tip (the robot base).
std_msgs/Header header

# Desired tip position (m); NaN until has_goal.
geometry_msgs/Point goal

# Measured tip position at this step (m); NaN until has_measurement.
geometry_msgs/Point tip

# Euclidean distance between goal and tip (m); NaN until there are both a goal and a
# measurement.
float64 error

# Distance below which the goal counts as reached (m).
float64 goal_tolerance

# True when error <= goal_tolerance.
bool success

# False until a goal has been received; goal is NaN and success false while false.
bool has_goal

# False until the first joint and tip measurements have arrived; tip and error are NaN, and
# success false, while false.
bool has_measurement

# Name of the controller that produced this status (e.g. the policy's name).
string controller

# Number of control steps taken since the current goal was received.
uint64 steps

# Number of inputs rejected since start (malformed or out-of-reach goals, non-finite
# measurements, steps without a command).
uint64 rejected_commands

# Wall-clock duration of the last control step (s).
float64 step_time

# Age of the measurements the last command was computed from, at the time it was sent (s):
# the joint_states -> joint_delta latency.
float64 measurement_age
