<?xml version="1.0" encoding="UTF-8"?>
<!-- Recovery subtrees shared by the mission trees (included with <include path="recoveries.xml"/>).
     As in Nav2's default tree: a RoundRobin of spin / back up / wait. -->
<root BTCPP_format="4">
  <!-- DWA deadlock or no progress: one recovery per failure, in turn. -->
  <BehaviorTree ID="NavigationRecovery">
    <RoundRobin name="NavRecoveries">
      <Spin name="Spin" spin_dist="1.57"/>
      <BackUp name="BackUp" backup_dist="0.30" backup_speed="0.05"/>
      <Wait name="Wait" wait_duration="3.0"/>
    </RoundRobin>
  </BehaviorTree>

  <!-- Tracking lost: turn back along wheel odometry and relocalise; failing that, spin slowly
       to see mapped structure again, or wait. -->
  <BehaviorTree ID="TrackingRecovery">
    <RoundRobin name="TrackingRecoveries">
      <RecoverTracking name="TurnBack" timeout_s="15.0"/>
      <Spin name="SpinToRelocalise" spin_dist="3.14"/>
      <Wait name="WaitForTracking" wait_duration="3.0"/>
    </RoundRobin>
  </BehaviorTree>
</root>
