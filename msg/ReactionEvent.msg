# One event of the iCub controller's reaction to a decision (or of a manual trajectory).
uint8 STARTED=0
uint8 STEP=1
uint8 DONE=2
uint8 REFUSED=3
uint8 PREEMPTED=4
uint8 ABORTED=5

std_msgs/Header header              # stamp: controller time of the event
uint8 kind                          # STARTED, STEP, DONE, REFUSED, PREEMPTED or ABORTED
uint32 reaction_id                  # reaction counter since start-up (0: not a reaction)
uint32 episode                      # recognizer episode of the decision
string behaviour                    # decision behaviour ("R", "D", "L"; "" for manual commands)
string object                       # decision object ("LO", "RO")
string step                         # step name from config/reactions.yaml
string step_kind                    # expression, blink, posture, gaze, hold, face_raw, manual
int32 step_index                    # index in the reaction's step list (-1: not about a step)
string part                         # head, right_arm, face, gaze
string[] joint_names                # joints commanded by the step
float64[] targets                   # joint targets, radians
bool has_target_point
geometry_msgs/Point target_point    # gaze target, metres, robot root frame (x backwards, z up)
string detail                       # e.g. "leb sur, reb sur"
string reason                       # why refused / preempted / aborted
