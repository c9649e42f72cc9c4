# Increment of the robot's six joints for one control step.
# Tubes are ordered innermost first: index 0 is tube 1 (innermost), index 2 tube 3 (outermost).

# stamp: the stamp of the state (joint states and tip) this command answers; a lockstep sim
# applies the command for its current tick by this stamp.
std_msgs/Header header

# Change of each tube's translation beta_i (m).
float64[3] delta_translation

# Change of each tube's rotation alpha_i about its own axis (rad).
float64[3] delta_rotation
