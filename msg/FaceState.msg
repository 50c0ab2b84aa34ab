# State of the iCub face (emotionInterface parts), published by the iCub controller at its state rate.
# Values are emotion codes (neu hap sad sur ang evi shy cun) or the raw code last sent (e.g. L08, S24).
std_msgs/Header header
string left_eyebrow        # leb
string right_eyebrow       # reb
string mouth               # mou
string eyelids             # eli, or raw eyelid code
bool eyelids_open          # false while a blink holds the eyelids closed (mock: exact; yarp/ros: as commanded)
uint32 blinks              # completed blinks since start (mock)
string eyelids_owner       # component owning the eyelids ("reaction", "blinker", ...; "" = none)
