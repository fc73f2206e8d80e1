<?xml version="1.0" encoding="UTF-8" ?>
<!-- Fast DDS profile of the team's nodes started by `ltl-coord run` (ltl_coord_cli.orchestrate
     sets FASTRTPS_DEFAULT_PROFILES_FILE / FASTDDS_DEFAULT_PROFILES_FILE to this file for every
     node it starts, unless the user set either variable). Discovery only: transports, QoS and
     the discovery range (ROS_AUTOMATIC_DISCOVERY_RANGE) stay as rmw_fastrtps sets them, so the
     project's tools and nodes started by hand still find the team.
     Why: a team's processes come up over a few seconds (Python imports, planning); with the
     default 5 initial announcements 100 ms apart, a participant whose announcements were all
     sent before a peer existed is found only at its next periodic announcement (every 3 s).
     Measured in docs/benchmarks.md (`ltl-coord bench messaging --variant team`). -->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <participant profile_name="ltl_coord_team" is_default_profile="true">
      <rtps>
        <builtin>
          <discovery_config>
            <initialAnnouncements>
              <count>100</count>
              <period>
                <nanosec>100000000</nanosec>
              </period>
            </initialAnnouncements>
          </discovery_config>
        </builtin>
      </rtps>
    </participant>
  </profiles>
</dds>
