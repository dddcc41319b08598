<?xml version="1.0" encoding="UTF-8"?>
<!-- Recovery subtrees shared by the mission trees (included with <include path="recoveries.xml"/>).
     As in Nav2's default tree: a RoundRobin of clear costmap / spin / back up / wait. -->
<root BTCPP_format="4">
  <!-- DWA deadlock, no path or no progress: one recovery per failure, in turn. The costmap is
       cleared round the robot and its goal, then a full turn lets the camera see again what is
       really there (Nav2 clears first too; its lidar sees all round at once). -->
  <BehaviorTree ID="NavigationRecovery">
    <RoundRobin name="NavRecoveries">
      <Sequence name="ClearAndLook">
        <ClearCostmap name="ClearCostmap" radius_m="3.0" goal_radius_m="1.5"/>
        <Spin name="Spin" spin_dist="6.28"/>
      </Sequence>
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
