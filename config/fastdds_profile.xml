<?xml version="1.0" encoding="UTF-8"?>
<!-- Fast DDS participant profile for the live graph (docs/contracts.md §6): a 16 MB shared-memory segment with
     4 MB messages, so a 640x480 depth frame goes out unfragmented, plus UDPv4 for other hosts.
     Use: export FASTRTPS_DEFAULT_PROFILES_FILE=<share>/hand_retarget_ros/config/fastdds_profile.xml -->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>hand_retarget_shm</transport_id>
        <type>SHM</type>
        <segment_size>16777216</segment_size>
        <maxMessageSize>4194304</maxMessageSize>
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>hand_retarget_udp</transport_id>
        <type>UDPv4</type>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="hand_retarget_participant" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>hand_retarget_shm</transport_id>
          <transport_id>hand_retarget_udp</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
        <builtin>
          <discovery_config>
            <!-- Discovery latency. A participant that is already up learns of a new one from its
                 initial announcements, but the new one learns of the old one only from its periodic
                 announcement (default every 3 s): a node starting into a running graph matched after
                 0.3-2.7 s on this machine. Announcing every 250 ms makes it 0.1-0.8 s (localhost: a few
                 hundred bytes per participant and peer per announcement). -->
            <initialAnnouncements>
              <count>10</count>
              <period><sec>0</sec><nanosec>50000000</nanosec></period>
            </initialAnnouncements>
            <leaseAnnouncement><sec>0</sec><nanosec>250000000</nanosec></leaseAnnouncement>
          </discovery_config>
        </builtin>
      </rtps>
    </participant>
  </profiles>
</dds>
