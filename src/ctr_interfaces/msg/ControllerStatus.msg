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

# What the controller is doing, and why it sends no command when it does not: one of
# STATE_*. reason says it in words (empty while STATE_CONTROLLING).
uint8 STATE_NO_MEASUREMENT=0    # no joint or tip measurement yet
uint8 STATE_NO_GOAL=1           # measurements, but no goal (or a reach ended)
uint8 STATE_CONTROLLING=2       # stepping towards the goal
uint8 STATE_MEASUREMENT_STALE=3 # none for measurement_timeout_s (wall time): no commands
uint8 state
string reason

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
