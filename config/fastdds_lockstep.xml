<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS profile for lockstep runs whose nodes are separate processes (ros2 launch of the
  demo launch files, tests): writers send a heartbeat every 50 ms instead of every 3 s, so a
  reliable subscriber acknowledges (and a lost sample is repaired) at once, and a source's
  bounded wait for acknowledgements at its end takes 0.04-0.05 s instead of 0.5-2.8 s
  (docs/shutdown.md).  Data and QoS are unchanged.  Whoever starts the processes sets it:

    export FASTRTPS_DEFAULT_PROFILES_FILE=$(ros2 pkg prefix sdc_guidance)/share/sdc_guidance/config/fastdds_lockstep.xml

  (the launch files do, unless one is set).  A composed run (sdc-guidance demo) needs none.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <data_writer profile_name="sdc_guidance_lockstep" is_default_profile="true">
    <times>
      <heartbeatPeriod><sec>0</sec><nanosec>50000000</nanosec></heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
