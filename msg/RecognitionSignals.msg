# Recognition signals of one episode, published at every mocap frame (paper eq. 7).
# Hypothesis k is behaviour behaviours[k] applied to object objects[k]; m behaviours x n objects in all.
uint8 IDLE=0
uint8 OBSERVING=1
uint8 DECIDED=2
uint8 REJECTED=3

std_msgs/Header header        # stamp: capture time of the frame these signals include
uint32 episode                # episode counter since start-up
uint8 state                   # IDLE, OBSERVING, DECIDED or REJECTED ("no known action": during the
                              # motion, or on the frame that ends it when the rest check retracts a decision)
string mode                   # recognizer mode (e.g. "paper")
string[] behaviours           # per hypothesis: behaviour name
string[] objects              # per hypothesis: object name
float64[] signals             # per hypothesis: recognition signal rs_k in [0, 1], sums to 1
float64[] cumulative_errors   # per hypothesis: score (paper mode: summed distance, metres)
float64 elapsed               # seconds since motion onset
uint32 frames                 # frames accumulated in this episode
