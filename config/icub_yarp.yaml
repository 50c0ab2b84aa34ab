# Overrides of config/icub.yaml for a real iCub (or the iCub simulator: robot /icubSim) over YARP.
# Load after icub.yaml (launch: backend:=yarp). Real backends start disarmed: call ~arm after checking the robot.
backend: yarp
blinker: {enabled: false}
yarp:
  robot: /icub
  ports:
    gaze: ""                      # set to /iKinGazeCtrl/xd:i when iKinGazeCtrl runs
    blinker: ""                   # set to /iCubBlinker/rpc when iCubBlinker runs
command_log:
  file: ""                        # e.g. /tmp/icub_controller_yarp.log
