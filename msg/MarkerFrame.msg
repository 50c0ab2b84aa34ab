# One motion-capture frame bridged from LCM (VZ4000 driver), positions in the calibrated world frame.
std_msgs/Header header            # stamp: host receive time of the frame; frame_id: mocap world frame
uint64 sequence                   # driver frame sequence number
float64 device_time               # device timestamp, seconds (unwrapped)
uint16[] tcm_ids                  # per marker: TCM id
uint16[] led_ids                  # per marker: LED id
string[] names                    # per marker: configured name ("" when not configured)
geometry_msgs/Point[] positions   # per marker: metres
bool[] visible                    # per marker: false when occluded / rejected by the driver
int8[] status                     # per marker: dmp_recognition_lcm/marker_frame_t STATUS_* code (0 visible,
                                  # 1 occluded, 2 missing, 3 jump-rejected); empty in recordings made before it
