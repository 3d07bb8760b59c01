# The simulator's episode status (/swingup/sim/status, reliable, transient local, depth 1):
# published when it changes, never per step. The supervisor follows this and the
# controller's action instead of the 1 kHz topics.
uint8 IDLE=0                    # holding, not stepping (no episode, or before the first command)
uint8 RUNNING=1                 # stepping an episode
uint8 AT_REST=2                 # the episode's arm is at rest with the bar clamped; stepping ended
uint8 HELD=3                    # stopped by a fault: bar clamped, arm braked (see fault)

uint8 FAULT_NONE=0
uint8 FAULT_WORKSPACE=1         # the pivot reached the edge of the arm's workspace
uint8 FAULT_PROTECTIVE_STOP=2   # a joint passed its URDF velocity limit (sim.limits urdf)
uint8 FAULT_WATCHDOG=3          # no valid command for the watchdog's time while moving

builtin_interfaces/Time stamp   # sim time of the change
uint32 episode
uint8 state                     # IDLE, RUNNING, AT_REST or HELD
uint64 step                     # last control step of the episode at the change (HELD at
                                # the workspace edge: the step that reached it, unpublished)
uint8 fault                     # FAULT_* (FAULT_NONE unless state is HELD)
string joint                    # the joint at fault ("" if none)
float64 value                   # its value at the fault (rad/s, N m or m), NaN if none
float64 limit                   # the limit it passed, NaN if none
string text                     # the reason in words
# The episode's arm against its URDF limits (set on AT_REST and HELD; NaN and "" otherwise):
float64 peak_joint_speed_ratio  # largest peak |joint velocity| / velocityLimit over the arm joints
float64 peak_joint_effort_ratio # largest peak |joint torque| / effortLimit over the arm joints
string limiting_joint           # the arm joint with the largest of the two ratios
