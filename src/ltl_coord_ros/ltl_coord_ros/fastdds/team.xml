<?xml version="1.0" encoding="UTF-8" ?>
<!-- Fast DDS profile of the team's nodes started by `ltl-coord run` (ltl_coord_cli.launch.dds
     sets FASTRTPS_DEFAULT_PROFILES_FILE / FASTDDS_DEFAULT_PROFILES_FILE to this file for every
     node it starts, unless the user set either variable). Discovery only: transports, QoS and
     the discovery range (ROS_AUTOMATIC_DISCOVERY_RANGE) stay as rmw_fastrtps sets them, so the
     project's tools and nodes started by hand still find the team.
     Why: a team's processes come up over a few seconds (Python imports, planning); with the
     default 5 initial announcements 100 ms apart, a participant whose announcements were all
     sent before a peer existed is found only at its next periodic announcement (every 3 s).
     30 announcements 100 ms apart bridge the 3 s to the first periodic one: measured, the last
     process ready -> time started fell from 1.4-2.1 s to 0.03-0.13 s for the paper team; 100
     announcements were no faster and cost 3x the sends (each one goes to every participant
     port of 127.0.0.1). Figures in docs/benchmarks.md. -->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <participant profile_name="ltl_coord_team" is_default_profile="true">
      <rtps>
        <builtin>
          <discovery_config>
            <initialAnnouncements>
              <count>30</count>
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
