<?xml version="1.0" encoding="UTF-8" ?>
<!--
  planner_scp: keep every DDS packet on this machine (design.md, "Keep DDS on this machine").

  Loaded through FASTDDS_DEFAULT_PROFILES_FILE by planner_scp.ros_env.configure_loopback(), together
  with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and a per-run ROS_DOMAIN_ID.

  * built-in transports off; the one user transport is UDPv4 whitelisted to 127.0.0.1
    (maxInitialPeersRange 32: up to 32 participants, i.e. processes, per domain on this host);
  * discovery: unicast to the initial peer 127.0.0.1 only; the metatraffic and user unicast
    locators are 127.0.0.1, and since unicast metatraffic locators are given Fast DDS creates no
    default multicast locator;
  * with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, rmw_fastrtps additionally clears every
    multicast locator and appends a shared-memory transport (same host only) and its own UDPv4
    transport whose destinations are the same 127.0.0.1 peers. Measured on this machine: no
    multicast packet (IpExt OutMcastPkts) and no packet on a non-loopback interface.
-->
<dds xmlns="http://www.eprosima.com">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>planner_scp_udp_loopback</transport_id>
        <type>UDPv4</type>
        <maxInitialPeersRange>32</maxInitialPeersRange>
        <interfaceWhiteList>
          <address>127.0.0.1</address>
        </interfaceWhiteList>
      </transport_descriptor>
    </transport_descriptors>

    <participant profile_name="planner_scp_loopback" is_default_profile="true">
      <rtps>
        <useBuiltinTransports>false</useBuiltinTransports>
        <userTransports>
          <transport_id>planner_scp_udp_loopback</transport_id>
        </userTransports>
        <defaultUnicastLocatorList>
          <locator>
            <udpv4>
              <address>127.0.0.1</address>
            </udpv4>
          </locator>
        </defaultUnicastLocatorList>
        <builtin>
          <metatrafficUnicastLocatorList>
            <locator>
              <udpv4>
                <address>127.0.0.1</address>
              </udpv4>
            </locator>
          </metatrafficUnicastLocatorList>
          <initialPeersList>
            <locator>
              <udpv4>
                <address>127.0.0.1</address>
              </udpv4>
            </locator>
          </initialPeersList>
        </builtin>
      </rtps>
    </participant>
  </profiles>
</dds>
