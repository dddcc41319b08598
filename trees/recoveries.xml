<?xml version="1.0" encoding="UTF-8"?>
<!-- Recovery subtrees shared by the mission trees (included with <include path="recoveries.xml"/>).
     As in Nav2's default tree: a RoundRobin of clear costmap / spin / back up / wait. -->
<root BTCPP_format="4">
  <!-- Navigation failed: the recovery depends on why (error_code, NavigateTo's output; see
       docs/navigation.md). Stuck where it stands (DEADLOCK, PROGRESS_TIMEOUT): back out along
       the way the robot came until it can turn in place (a narrow pocket, a bent one); failing
       that, Nav2's straight back-up, then a quarter turn; the RecoveryNode re-plans from there.
       A goal that cannot be stood on (GOAL_IN_COLLISION, GOAL_OUTSIDE_MAP, NO_GOAL), after
       NavigateTo has tried the other poses of the face's viewpoint region: no motion helps, so
       this fails and the face is skipped at once.
       Anything else (NO_PATH, DETOUR, BLOCKED_BY_UNMAPPED, time limits): one recovery per
       failure, in turn. The costmap is cleared round the robot and its goal, then a full turn
       lets the camera see again what is really there (Nav2 clears first too; its lidar sees
       all round at once). -->
  <BehaviorTree ID="NavigationRecovery">
    <Fallback name="ByCause">
      <Sequence name="Stuck">
        <NavErrorIs name="IsStuck" codes="DEADLOCK;PROGRESS_TIMEOUT" error_code="{error_code}"/>
        <Fallback name="BackOut">
          <BackOut name="BackOutAlongTrail" max_dist="2.0" speed="0.08"/>
          <BackUp name="BackUpThenReplan" backup_dist="0.30" backup_speed="0.05"/>
          <Spin name="TurnAway" spin_dist="1.57"/>
        </Fallback>
      </Sequence>
      <Sequence name="GoalUsable">
        <Inverter name="NotGoalError">
          <NavErrorIs name="IsGoalError" codes="GOAL_IN_COLLISION;GOAL_OUTSIDE_MAP;NO_GOAL" error_code="{error_code}"/>
        </Inverter>
        <RoundRobin name="NavRecoveries">
          <Sequence name="ClearAndLook">
            <ClearCostmap name="ClearCostmap" radius_m="3.0" goal_radius_m="1.5"/>
            <Spin name="Spin" spin_dist="6.28"/>
          </Sequence>
          <BackUp name="BackUp" backup_dist="0.30" backup_speed="0.05"/>
          <Wait name="Wait" wait_duration="3.0"/>
        </RoundRobin>
      </Sequence>
    </Fallback>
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

  <!-- Groot2 node model of the custom nodes used here: regenerate it (docs/trees.md), do not edit -->
  <TreeNodesModel>
    <Control ID="RoundRobin"/>
    <Action ID="BackOut">
      <input_port name="max_dist" type="double" default="2.0">longest back-out before giving up (m) (&gt; 0)</input_port>
      <input_port name="speed" type="double" default="0.08">reverse speed (m/s) (&gt; 0)</input_port>
    </Action>
    <Action ID="BackUp">
      <input_port name="backup_dist" type="double" default="0.3">distance (m) (&gt;= 0)</input_port>
      <input_port name="backup_speed" type="double" default="0.05">speed (m/s) (&gt; 0)</input_port>
    </Action>
    <Action ID="ClearCostmap">
      <input_port name="radius_m" type="double" default="3.0">cleared radius around the robot (m) (&gt;= 0)</input_port>
      <input_port name="goal_radius_m" type="double" default="1.5">cleared radius around the navigation goal (m) (&gt;= 0)</input_port>
    </Action>
    <Action ID="RecoverTracking">
      <input_port name="timeout_s" type="double" default="20.0">give up after this long (&gt; 0)</input_port>
      <input_port name="turn_speed_radps" type="double" default="0.6">turning speed (&gt; 0)</input_port>
      <input_port name="back_speed_mps" type="double" default="0.08">reverse speed (&gt;= 0)</input_port>
      <input_port name="max_back_m" type="double" default="0.4">longest reverse (&gt;= 0)</input_port>
    </Action>
    <Action ID="Spin">
      <input_port name="spin_dist" type="double" default="1.57">angle to turn (rad)</input_port>
    </Action>
    <Action ID="Wait">
      <input_port name="wait_duration" type="double" default="5.0">duration (s) (&gt;= 0)</input_port>
    </Action>
    <Condition ID="NavErrorIs">
      <input_port name="error_code" type="NavError" default="none">the code to test (from NavigateTo)</input_port>
      <input_port name="codes" type="std::string">NavError names separated by ';'</input_port>
    </Condition>
  </TreeNodesModel>
</root>
