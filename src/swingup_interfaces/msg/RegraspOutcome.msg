# Why a regrasp ended as it did: a typed reason beside the sentence, so that clients
# (the supervisor, scripts/sweep's legend, a user's own code) branch on the code, never on
# the words. The Python mirror is swingup_controller.outcome (test_interfaces keeps the
# two equal); the codes are stable: new ones are added, none is renumbered.

uint8 SUCCESS=0
uint8 REFUSED=1                 # refused before anything moved
uint8 FAILED=2                  # started, did not end clamped at the goal

# reason: NONE on success; 1-19 refusals (the planner's checks); 20-39 failures
uint8 NONE=0
uint8 BAD_REQUEST=1             # a field is NaN, out of range or of the wrong kind
uint8 BUSY=2                    # another regrasp is running
uint8 NOTHING_TO_REGRASP=3      # theta_initial and theta_goal are the same angle
uint8 NO_PITCH=4                # no pitch passes eqs. (23)-(26) and the added checks
uint8 TRAVEL=5                  # the swing needs more pivot travel than the arm has
uint8 ENERGY_GAP=6              # neither (23) nor (25): the energy gap is too small
uint8 GOAL_NEAR_UPRIGHT=7       # (24): the goal is within lambda of upright
uint8 SAME_SIDE=8               # (26): start and goal on the same side of upright
uint8 NO_BREAKAWAY=9            # the impact cannot break the bar free of the jaws
uint8 WOULD_STICK=10            # friction would stop the bar short of the goal
uint8 ROLLOUT_FAILS=11          # the model rollout of the plan does not reach DONE
uint8 PITCH_REFUSED=12          # the requested pitch fails another check
uint8 UNAVAILABLE=13            # a node the regrasp needs is not there
uint8 ARM_LIMIT=14              # the arm's joint speed or effort limits do not allow it
uint8 NO_CATCH=20               # timeout before the goal ellipse (eq. 22) was reached
uint8 NOT_SETTLED=21            # timeout after the catch: the arm did not come to rest
uint8 LINEAR_SLIP=22            # the grip lost the bar linearly (eq. 11 violated)
uint8 CLAMP_LOST=23             # the clamp did not hold the bar after the catch
uint8 WORKSPACE=24              # the pivot reached the edge of the arm's workspace
uint8 INACCURATE=25             # ended clamped, but farther from the goal than allowed
uint8 LOST_STATE=26             # a state arrived too late or not at all
uint8 PROTECTIVE_STOP=27        # a joint passed its velocity or effort limit
uint8 CONTROLLER_LOST=28        # the controller stopped answering
uint8 SIMULATOR_LOST=29         # the simulator stopped stepping
uint8 CANCELED=30               # cancelled by the client
uint8 INTERNAL_ERROR=31         # a bug: the sentence says where
uint8 OTHER=39

uint8 outcome                   # SUCCESS, REFUSED or FAILED
uint8 reason                    # one of the reason codes above
string text                     # the same, in words, with the figures
