<?xml version="1.0" encoding="UTF-8"?>
<!-- Fast DDS participant defaults for a replay's own domain (ladle-twin replay sets
     FASTRTPS_DEFAULT_PROFILES_FILE to this file unless the environment names one).
     A replay starts a player and four or five node processes at once. Discovered on localhost
     (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST), a participant that misses the others' first
     announcements waits for their next periodic one: 3 s by default, seen in 5 of 7 replays
     here. Every 0.5 s instead, the graph is up in at most about 1 s. -->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <participant profile_name="ladle_twin_replay" is_default_profile="true">
      <rtps>
        <builtin>
          <discovery_config>
            <leaseAnnouncement><sec>0</sec><nanosec>500000000</nanosec></leaseAnnouncement>
          </discovery_config>
        </builtin>
      </rtps>
    </participant>
  </profiles>
</dds>
