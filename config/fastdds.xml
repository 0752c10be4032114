<?xml version="1.0" encoding="UTF-8" ?>
<!-- Fast DDS defaults for this stack (./mde env exports FASTRTPS_DEFAULT_PROFILES_FILE).
     Camera frames are about 1 MB: they travel in fragments, and a lost fragment waits for the
     writer's next heartbeat before it is resent. Fast DDS's default heartbeat period is 3 s,
     which showed as frames arriving 1-2 s late; 50 ms keeps repairs prompt. -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <data_writer profile_name="mde_default_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod><sec>0</sec><nanosec>50000000</nanosec></heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
