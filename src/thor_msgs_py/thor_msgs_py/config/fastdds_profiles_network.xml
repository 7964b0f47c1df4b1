<?xml version="1.0" encoding="UTF-8" ?>
<!--
  The network variant (THOR_DDS_NETWORK=1, thor-launch - -network: a real multi-machine setup):
  fastdds_profiles.xml without its transports, so Fast DDS uses its built-in ones (shared
  memory, UDPv4 on every interface). Keep the rest the same as fastdds_profiles.xml (tested).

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
-->
<dds xmlns="http://www.eprosima.com">
  <profiles>
    <participant profile_name="thor_participant" is_default_profile="true">
      <rtps>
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
