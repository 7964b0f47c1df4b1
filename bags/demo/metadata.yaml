rosbag2_bagfile_information:
  version: 9
  storage_identifier: mcap
  duration:
    nanoseconds: 12000000000
  starting_time:
    nanoseconds_since_epoch: 0
  message_count: 20973
  topics_with_message_count:
  - topic_metadata:
      name: /thor/mode
      type: std_msgs/msg/String
      serialization_format: cdr
      offered_qos_profiles: []
      type_description_hash: RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18
    message_count: 4
  - topic_metadata:
      name: /clock
      type: rosgraph_msgs/msg/Clock
      serialization_format: cdr
      offered_qos_profiles: []
      type_description_hash: RIHS01_692f7a66e93a3c83e71765d033b60349ba68023a8c689a79e48078bcb5c58564
    message_count: 3001
  - topic_metadata:
      name: /thor/actuators
      type: sensor_msgs/msg/JointState
      serialization_format: cdr
      offered_qos_profiles: []
      type_description_hash: RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e
    message_count: 3000
  - topic_metadata:
      name: /thor/setpoint/body_rate
      type: geometry_msgs/msg/Vector3Stamped
      serialization_format: cdr
      offered_qos_profiles: []
      type_description_hash: RIHS01_d4829622288cbb443886e7ea94ea5671a3b1be6bab4ad04224432a65f7d7887a
    message_count: 303
  - topic_metadata:
      name: /thor/diagnostics
      type: diagnostic_msgs/msg/DiagnosticArray
      serialization_format: cdr
      offered_qos_profiles: []
      type_description_hash: RIHS01_5a8a36efb05fb25070fa0fb3810290c0e6cd4862b54a8fb975a1ee8dc55a333e
    message_count: 25
  - topic_metadata:
      name: /thor/sim/tick
      type: std_msgs/msg/Int64MultiArray
      serialization_format: cdr
      offered_qos_profiles: []
      type_description_hash: RIHS01_e60f9fe34d697f0939ad49d33158693c1277fbac0e2f04b7c2995dc21c89b422
    message_count: 3000
  - topic_metadata:
      name: /thor/imu
      type: sensor_msgs/msg/Imu
      serialization_format: cdr
      offered_qos_profiles: []
      type_description_hash: RIHS01_7d9a00ff131080897a5ec7e26e315954b8eae3353c3f995c55faf71574000b5b
    message_count: 6000
  - topic_metadata:
      name: /thor/mag
      type: sensor_msgs/msg/MagneticField
      serialization_format: cdr
      offered_qos_profiles: []
      type_description_hash: RIHS01_e80f32f56a20486c9923008fc1a1db07bbb273cbbf6a5b3bfa00835ee00e4dff
    message_count: 1200
  - topic_metadata:
      name: /thor/mocap/pose
      type: geometry_msgs/msg/PoseStamped
      serialization_format: cdr
      offered_qos_profiles: []
      type_description_hash: RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8
    message_count: 1440
  - topic_metadata:
      name: /thor/ground_truth/odom
      type: nav_msgs/msg/Odometry
      serialization_format: cdr
      offered_qos_profiles: []
      type_description_hash: RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0
    message_count: 3000
  compression_format: ''
  compression_mode: ''
  relative_file_paths:
  - demo_0.mcap
  files:
  - path: demo_0.mcap
    starting_time:
      nanoseconds_since_epoch: 0
    duration:
      nanoseconds: 12000000000
    message_count: 20973
  custom_data: null
  ros_distro: jazzy
