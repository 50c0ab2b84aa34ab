# Overrides of config/icub.yaml for a real iCub (or the iCub simulator: robot icubSim) over YARP; see
# docs/icub.md. Load after icub.yaml (launch: backend:=yarp overlay_file:=.../icub_yarp.yaml).
# Real backends start disarmed: call ~arm after checking the robot.
backend: yarp
blinker: {enabled: false}           # the robot's own blinker (or none) owns the eyelids
# yarp:
#   robot: /icub                    # icubSim for the simulator (launch: robot:=icubSim)
#   name_server: {host: "", port: 10000, namespace: ""}   # launch: yarp_host:=, yarp_port:=, yarp_namespace:=
#   ports:
#     gaze: /iKinGazeCtrl/xd:i      # when iKinGazeCtrl runs
#     blinker: /iCubBlinker/rpc     # when iCubBlinker runs
# command_log:
#   file: icub_controller_yarp.log  # relative to the node's working directory (~/.ros)
