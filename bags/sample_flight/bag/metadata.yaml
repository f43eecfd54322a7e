rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data: null
  duration:
    nanoseconds: 4903924135
  files:
  - duration:
      nanoseconds: 4903924135
    message_count: 3902
    path: bag.mcap
    starting_time:
      nanoseconds_since_epoch: 1798065939798867813
  message_count: 3902
  relative_file_paths:
  - bag.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 1798065939798867813
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 1920
    topic_metadata:
      name: /hums/sensors/tip
      offered_qos_profiles: []
      serialization_format: cdr
      type: sensor_msgs/msg/JointState
      type_description_hash: 
        RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e
  - message_count: 0
    topic_metadata:
      name: /hums/sensors/hub
      offered_qos_profiles: []
      serialization_format: cdr
      type: geometry_msgs/msg/WrenchStamped
      type_description_hash: 
        RIHS01_8dc3deaf06b2ab281f9f9a742a8961c328ca7cec16e3fd6586d3a5c83fa78f77
  - message_count: 0
    topic_metadata:
      name: /hums/sensors/accel/pilot_seat
      offered_qos_profiles: []
      serialization_format: cdr
      type: sensor_msgs/msg/Imu
      type_description_hash: 
        RIHS01_7d9a00ff131080897a5ec7e26e315954b8eae3353c3f995c55faf71574000b5b
  - message_count: 0
    topic_metadata:
      name: /hums/sensors/accel/wing_tip
      offered_qos_profiles: []
      serialization_format: cdr
      type: sensor_msgs/msg/Imu
      type_description_hash: 
        RIHS01_7d9a00ff131080897a5ec7e26e315954b8eae3353c3f995c55faf71574000b5b
  - message_count: 0
    topic_metadata:
      name: /hums/sensors/accel/hub
      offered_qos_profiles: []
      serialization_format: cdr
      type: sensor_msgs/msg/Imu
      type_description_hash: 
        RIHS01_7d9a00ff131080897a5ec7e26e315954b8eae3353c3f995c55faf71574000b5b
  - message_count: 15
    topic_metadata:
      name: /hums/tacho
      offered_qos_profiles: []
      serialization_format: cdr
      type: hums_interfaces/msg/Tacho
      type_description_hash: 
        RIHS01_e25eda611dc0b889ebbc31f4ad5ae4303b20bbe48ce289dce64cfefdd0fbc941
  - message_count: 3
    topic_metadata:
      name: /hums/flight_state
      offered_qos_profiles: []
      serialization_format: cdr
      type: hums_interfaces/msg/FlightState
      type_description_hash: 
        RIHS01_236e6c1cb1bb4ed45d015298b251c89b8dca5935837e3419676f5843565dd379
  - message_count: 1
    topic_metadata:
      name: /hums/truth/config
      offered_qos_profiles: []
      serialization_format: cdr
      type: std_msgs/msg/String
      type_description_hash: 
        RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18
  - message_count: 1
    topic_metadata:
      name: /hums/mmae/config
      offered_qos_profiles: []
      serialization_format: cdr
      type: std_msgs/msg/String
      type_description_hash: 
        RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18
  - message_count: 1920
    topic_metadata:
      name: /hums/mmae/probabilities
      offered_qos_profiles: []
      serialization_format: cdr
      type: hums_interfaces/msg/HypothesisProbabilities
      type_description_hash: 
        RIHS01_40d62ec40787b74a0da5e4cecaf011839094433d3d6b7dd43692b6a549153cd8
  - message_count: 15
    topic_metadata:
      name: /hums/mmae/decision
      offered_qos_profiles: []
      serialization_format: cdr
      type: hums_interfaces/msg/RevolutionDecision
      type_description_hash: 
        RIHS01_c98df3022c7ae8a05cbead6b125c6e560f8eb92d0aa14ee6bc91e76f470139d2
  - message_count: 3
    topic_metadata:
      name: /hums/mmae/run_evidence
      offered_qos_profiles: []
      serialization_format: cdr
      type: hums_interfaces/msg/RunEvidence
      type_description_hash: 
        RIHS01_af050a6aff3f851ffc25df5aff7209f52a9bb3b56b5acdfc31dc0a034b1e272c
  - message_count: 3
    topic_metadata:
      name: /hums/ground_station/verdict
      offered_qos_profiles: []
      serialization_format: cdr
      type: hums_interfaces/msg/GroundStationVerdict
      type_description_hash: 
        RIHS01_19341d2c3435a302145ab51e39cc0749d29c205fdc9e8432d95fd751d0571db3
  - message_count: 21
    topic_metadata:
      name: /diagnostics
      offered_qos_profiles: []
      serialization_format: cdr
      type: diagnostic_msgs/msg/DiagnosticArray
      type_description_hash: 
        RIHS01_5a8a36efb05fb25070fa0fb3810290c0e6cd4862b54a8fb975a1ee8dc55a333e
  version: 9
