# The controller's answer to one ObjectState: what the arm and the gripper do next.

uint8 IDLE=0     # no regrasp: hold the bar clamped, keep the arm at rest
uint8 IMPACT=1   # initial impact, eqs. (20)-(21)
uint8 SWING=2    # energy law, eq. (18), grip force eq. (11)
uint8 CATCH=3    # goal ellipse reached (eq. 22): clamp, Algorithm 1 line 11
uint8 BRAKE=4    # bring the arm to rest with the bar clamped, line 12
uint8 DONE=5     # regrasp finished: bar clamped at the goal, arm at rest
uint8 ABORTED=6  # regrasp given up (timeout, cancel, linear slip, lost state)
uint8 PROBE=7    # identifying the bar before the impact (issue 13, controller.identify)

std_msgs/Header header        # stamp: sim time of the state this answers
uint64 step                   # the ObjectState.step this command answers
uint32 episode                # the ObjectState.episode this command answers
float64 pivot_acceleration    # m/s^2, horizontal pivot acceleration to realise
float64 normal_force          # N, per-jaw normal force to apply
uint8 phase                   # Algorithm 1 phase, one of the constants above
