# diagnostic_aggregator analyzers (launch/inspection.launch aggregator:=true): /diagnostics -> /diagnostics_agg,
# shown by rqt_robot_monitor as Recognition (the recognizer node's statuses: diagnostic_updater names them
# "recognizer: input", "... latency", "... markers", "... episodes" and, from the driver's LCM status channel,
# "recognizer: driver") and Robot (the iCub controller's "icub_controller: ..." statuses).
pub_rate: 1.0          # Hz
base_path: ""
analyzers:
  recognition:
    type: diagnostic_aggregator/AnalyzerGroup
    path: Recognition
    analyzers:
      recognizer:
        type: diagnostic_aggregator/GenericAnalyzer
        path: Recognizer
        startswith: ["recognizer: input", "recognizer: latency", "recognizer: markers", "recognizer: episodes"]
        timeout: 5.0
      mocap:
        type: diagnostic_aggregator/GenericAnalyzer
        path: VZ4000 driver
        startswith: ["recognizer: driver"]
        timeout: 5.0
  robot:
    type: diagnostic_aggregator/GenericAnalyzer
    path: Robot
    startswith: ["icub_controller"]
    timeout: 5.0
