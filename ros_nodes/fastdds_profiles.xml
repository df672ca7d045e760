<?xml version="1.0" encoding="UTF-8" ?>
<!-- Fast DDS defaults for the cosim ROS processes (run_with_ros sets FASTRTPS_DEFAULT_PROFILES_FILE
     to this file unless it is set already). Reliable writers announce what they have sent every
     3 s by default, and wait_for_all_acked at the end of a run waited for that heartbeat (up to
     3 s per run); 50 ms makes the final acknowledgement prompt at a negligible cost. -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="cosim_default_participant" is_default_profile="true">
    <rtps>
      <builtin>
        <discovery_config>
          <leaseAnnouncement>
            <sec>0</sec>
            <nanosec>250000000</nanosec>
          </leaseAnnouncement>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
  <publisher profile_name="cosim_default_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod>
        <sec>0</sec>
        <nanosec>50000000</nanosec>
      </heartbeatPeriod>
    </times>
  </publisher>
</profiles>
