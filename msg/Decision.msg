# A recognition decision: the Upsilon ratio rule fired (paper section 3.4). One per episode.
std_msgs/Header header                  # stamp: capture time of the deciding frame
uint32 episode                          # episode counter since start-up
string behaviour                        # decided behaviour name (e.g. "R", "D", "L")
string object                           # decided object name (e.g. "LO", "RO")
geometry_msgs/Point object_position     # object centre at onset, metres, in header.frame_id (mocap world)
float64 ratio                           # rs_1 / rs_2 reached at the decision
float64 threshold                       # the Upsilon in force
float64 latency                         # seconds from motion onset to the decision
uint32 frames                           # frames observed when deciding
string mode                             # recognizer mode that decided
