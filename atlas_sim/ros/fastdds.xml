<?xml version="1.0" encoding="UTF-8" ?>
<!-- Fast DDS settings of every process of an atlas run (atlas_sim.ros.master sets
     FASTRTPS_DEFAULT_PROFILES_FILE to this file unless it is set already).
     Reliable writers repair a lost sample within 50 ms instead of Fast DDS's default 3 s
     heartbeat period, so that the last samples of a node that exits at shutdown reach
     the recorder within the node's flush limit (atlas_msgs/LOCKSTEP.md, shutdown). -->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <data_writer profile_name="atlas_writer" is_default_profile="true">
      <times>
        <heartbeatPeriod><sec>0</sec><nanosec>50000000</nanosec></heartbeatPeriod>
      </times>
    </data_writer>
  </profiles>
</dds>
