<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS profile of the THOR graph (thor_msgs_py.env points FASTRTPS_DEFAULT_PROFILES_FILE
  here unless the user has set it). It changes no ROS QoS policy: rmw_fastrtps still
  applies the ROS QoS of every publisher and subscription over these defaults; it sets thread scheduling and the
  reliable writers' heartbeat period.

  timed_events_thread SCHED_BATCH (Linux policy 3, priority 0): every reliable sample sent to
  a reliable reader restarts that reader proxy's nack-suppression timer, which wakes the
  participant's event thread; as an ordinary (SCHED_OTHER) thread it preempted the
  publishing thread and they took turns on the writer's mutex (the simulator: 22-52 context
  switches per control tick, 8-14 with this profile; python -m thor_msgs_py.graph_bench with
  THOR_FASTDDS_PROFILE=0 and without). A SCHED_BATCH thread does not preempt on wake-up; the
  timer still runs, on an idle core or the next slice (docs/nodes.md, "Fast DDS profile").

  data_writer heartbeatPeriod 50 ms (Fast DDS: 3 s): a sample a reader misses (seen under
  load: one /clock sample, the recorder's /clock stream then held back until the repair) is
  repaired after the writer's next heartbeat. With 3 s the recorder logged an unstamped mode
  change 3 s early, and a lost tick would have cost the lockstep its 1 s command timeout.
  rmw_fastrtps applies the ROS QoS (reliability, history, durability) over this profile.

  Transports: UDPv4 on the loopback interface only (interfaceWhiteList 127.0.0.1), listed
  first, so that it binds the RTPS ports: every socket Fast DDS receives on is bound to
  127.0.0.1 and nothing from another machine reaches a node (the defaults bind 0.0.0.0).
  Under ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST rmw_fastrtps (8.4.3) appends its own shared
  memory transport (the data path between the nodes) and a UDPv4 transport without a
  whitelist; the latter finds the ports taken and keeps only send sockets (0.0.0.0 and each
  interface's address, ephemeral ports, never read: test_graph_faults). A shared-memory
  transport listed here too would be a second one, and every sample would go out twice (the
  lockstep flight ran slower). A real multi-machine setup uses fastdds_profiles_network.xml
  instead (THOR_DDS_NETWORK=1, thor-launch - -network): the same without the transports.
  docs/nodes.md, "Sockets".
-->
<dds xmlns="http://www.eprosima.com">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>thor_udp_loopback</transport_id>
        <type>UDPv4</type>
        <interfaceWhiteList>
          <address>127.0.0.1</address>
        </interfaceWhiteList>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="thor_participant" is_default_profile="true">
      <rtps>
        <useBuiltinTransports>false</useBuiltinTransports>
        <userTransports>
          <transport_id>thor_udp_loopback</transport_id>
        </userTransports>
        <timed_events_thread>
          <scheduling_policy>3</scheduling_policy>
          <priority>0</priority>
        </timed_events_thread>
      </rtps>
    </participant>
    <data_writer profile_name="thor_writer" is_default_profile="true">
      <times>
        <heartbeatPeriod><sec>0</sec><nanosec>50000000</nanosec></heartbeatPeriod>
      </times>
    </data_writer>
  </profiles>
</dds>
