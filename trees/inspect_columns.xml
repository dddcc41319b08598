<?xml version="1.0" encoding="UTF-8"?>
<!-- The paper's mission (Meng et al. 2025), the default of `bridge-inspect run`:
     advance until a column is found, then for the current column visit its nearest open face,
     align, capture; when the column is done, go to the unvisited column with the most points;
     when every known column is done, look past the last one for more (beyond the paper).
     Perceive runs once per tick in front of everything (ReactiveSequence); tracking loss and
     navigation failures go through Nav2-style recovery subtrees. -->
<root BTCPP_format="4" main_tree_to_execute="InspectColumns">
  <include path="recoveries.xml"/>
  <include path="align.xml"/>

  <BehaviorTree ID="InspectColumns">
    <ReactiveSequence name="Mission">
      <Perceive name="Perceive"/>
      <RecoveryNode name="TrackingGuard" number_of_retries="6">
        <IsTrackingOk name="IsTrackingOk"/>
        <SubTree ID="TrackingRecovery" name="RecoverTracking"/>
      </RecoveryNode>
      <Sequence name="Inspect">
        <AdvanceUntilColumnFound name="FindFirstColumn" speed_mps="0.15" max_distance_m="2.0" search_sweep_deg="90"/>
        <Fallback name="UntilDone">
          <Repeat name="Campaign" num_cycles="-1">
            <Sequence name="InspectAndExplore">
              <Fallback name="KnownColumns">
                <Repeat name="EachFace" num_cycles="-1">
                  <Sequence name="NextFace">
                    <Inverter name="NotDone">
                      <AllColumnsDone name="AllDone"/>
                    </Inverter>
                    <DismissStrayColumns name="OnlyInCorridor" corridor="{corridor}"/>
                    <SelectTarget name="SelectTarget" order="paper" target="{target}"/>
                    <SubTree ID="InspectFace" name="InspectFace" target="{target}"/>
                  </Sequence>
                </Repeat>
                <AllColumnsDone name="KnownDone"/>
              </Fallback>
              <ExploreForColumns name="LookForMore" step_m="4.0" corridor="{corridor}"/>
            </Sequence>
          </Repeat>
          <AllColumnsDone name="Finished"/>
        </Fallback>
      </Sequence>
    </ReactiveSequence>
  </BehaviorTree>

  <!-- One face: navigate (with recoveries), align, capture (re-aligning when checks fail, and
       first driving to the goal again if the map moved it meanwhile: FollowGoal succeeds at
       once when the robot is still there); a face that cannot be reached is skipped so the
       mission goes on, and a face skipped meanwhile (tracking lost there too often) stops its
       acquisition at once (WhileOpen). -->
  <BehaviorTree ID="InspectFace">
    <Fallback name="FaceOrSkip">
      <ReactiveSequence name="WhileOpen">
        <Inverter name="FaceOpen">
          <FaceDone name="FaceDone" target="{target}"/>
        </Inverter>
        <Sequence name="Acquire">
          <RecoveryNode name="NavigateWithRecovery" number_of_retries="4">
            <NavigateTo name="NavigateTo" target="{target}" error_code="{nav_error}" standoff_band_m="0.15" max_lateral_m="0.3" max_view_angle_deg="15"/>
            <SubTree ID="NavigationRecovery" name="NavRecovery" error_code="{nav_error}"/>
          </RecoveryNode>
          <RetryUntilSuccessful name="RealignAndCapture" num_attempts="3">
            <Sequence name="AlignCapture">
              <NavigateTo name="FollowGoal" target="{target}" standoff_band_m="0.15" max_lateral_m="0.3" max_view_angle_deg="15"/>
              <SubTree ID="AlignToFace" name="AlignToFace" target="{target}"/>
              <CaptureImages name="CaptureImages" target="{target}" count="3"/>
            </Sequence>
          </RetryUntilSuccessful>
        </Sequence>
      </ReactiveSequence>
      <SkipFace name="SkipFace" target="{target}"/>
    </Fallback>
  </BehaviorTree>

  <!-- Groot2 node model of the custom nodes used here: regenerate it (docs/trees.md), do not edit -->
  <TreeNodesModel>
    <Control ID="RecoveryNode">
      <input_port name="number_of_retries" type="int" default="1">recoveries before it fails (&gt;= 0)</input_port>
    </Control>
    <Action ID="AdvanceUntilColumnFound">
      <input_port name="speed_mps" type="double" default="0.15">forward speed (m/s) (&gt;= 0)</input_port>
      <input_port name="max_distance_m" type="double" default="2.0">straight distance before a search (&gt;= 0)</input_port>
      <input_port name="stop_distance_m" type="double" default="0.7">nearest obstacle allowed ahead (depth) (&gt;= 0)</input_port>
      <input_port name="search_w_radps" type="double" default="0.4">turning speed while searching (&gt; 0)</input_port>
      <input_port name="search_sweep_deg" type="double" default="90.0">look this far left and right (180: full circle) (&gt;= 0, &lt;= 180)</input_port>
      <input_port name="max_searches" type="int" default="4">searches before giving up (&gt;= 1)</input_port>
      <input_port name="min_columns" type="int" default="1">columns that end the advance (&gt;= 1)</input_port>
    </Action>
    <Action ID="CaptureImages">
      <input_port name="target" type="Target">face being photographed</input_port>
      <input_port name="count" type="int" default="3">images per face (&gt;= 1)</input_port>
      <input_port name="standoff_m" type="double" default="-1.0">stand-off distance; &lt;= 0: the mission's</input_port>
      <input_port name="settle_s" type="double" default="0.3">wait this long after stopping (&gt;= 0)</input_port>
      <input_port name="max_retakes" type="int" default="5">failed images before giving up (re-align) (&gt;= 0)</input_port>
      <input_port name="min_sharpness" type="double" default="30.0">variance of the Laplacian (&gt;= 0)</input_port>
      <input_port name="distance_tol_m" type="double" default="0.2">allowed error of the camera-to-face distance (&gt; 0)</input_port>
      <input_port name="max_view_angle_deg" type="double" default="20.0">largest angle to the face normal (&gt; 0, &lt;= 90)</input_port>
      <input_port name="min_column_share" type="double" default="0.3">smallest share of column pixels (&gt;= 0, &lt;= 1)</input_port>
      <input_port name="timeout_s" type="double" default="20.0">give up when no good image came in this long (&gt; 0)</input_port>
      <input_port name="reaim_deg" type="double" default="2.0">yaw step between the images of a face (0: none) (&gt;= 0, &lt;= 10)</input_port>
      <input_port name="stream" type="std::string" default="inspection">inspection (full resolution, where there is one) | frame</input_port>
      <input_port name="on_the_turn" type="bool" default="false">images after the first on consecutive frames of a slow turn</input_port>
    </Action>
    <Action ID="DismissStrayColumns">
      <input_port name="end_gap_m" type="double" default="8.0">corridor: this far along past the farthest inspected column (m; 0: no end) (&gt;= 0)</input_port>
      <input_port name="corridor_margin_m" type="double" default="4.0">corridor: this far across outside the inspected rows (m; 0: no limit) (&gt;= 0)</input_port>
      <output_port name="corridor" type="Corridor">where the bridge's columns can be</output_port>
    </Action>
    <Action ID="ExploreForColumns">
      <input_port name="step_m" type="double" default="4.0">how far beyond the last column to look (&gt; 0)</input_port>
      <input_port name="direction_deg" type="double" default="0.0">direction of the viaduct in the map frame</input_port>
      <input_port name="max_range_m" type="double" default="60.0">never explore farther than this from the start (&gt; 0)</input_port>
      <input_port name="xy_tol_m" type="double" default="0.4">how close to the exploration goal is close enough (&gt; 0)</input_port>
      <input_port name="sweep_deg" type="double" default="360.0">turn this far on the spot at the goal (0: none) (&gt;= 0)</input_port>
      <input_port name="sweep_radps" type="double" default="0.5">turn rate of the sweep (slow enough to keep tracking) (&gt; 0)</input_port>
      <input_port name="look_across" type="bool" default="true">first look at the mirror image of unpaired columns</input_port>
      <input_port name="view_m" type="double" default="2.5">distance from a mirror image to look at it from (&gt; 0)</input_port>
      <input_port name="corridor" type="Corridor">from DismissStrayColumns (unset: one of this node's own, 8 m / 4 m)</input_port>
    </Action>
    <Action ID="NavigateTo">
      <input_port name="target" type="Target">face to reach (from SelectTarget)</input_port>
      <input_port name="standoff_m" type="double" default="-1.0">stand-off distance; &lt;= 0: the mission's</input_port>
      <input_port name="xy_tol_m" type="double" default="-1.0">position tolerance; &lt;= 0: the mission's</input_port>
      <input_port name="yaw_tol_rad" type="double" default="-1.0">heading tolerance; &lt;= 0: the mission's</input_port>
      <input_port name="follow_m" type="double" default="0.05">re-send the goal when it moved more than this (&gt;= 0)</input_port>
      <input_port name="timeout_s" type="double" default="300.0">give up after this long (every wait is bounded) (&gt; 0)</input_port>
      <input_port name="budget_base_s" type="double" default="40.0">time budget: this much, plus budget_s_per_m ... (&gt;= 0)</input_port>
      <input_port name="budget_s_per_m" type="double" default="0.0">... times the distance to the goal at the start (0: no budget) (&gt;= 0)</input_port>
      <input_port name="standoff_band_m" type="double" default="0.0">viewpoint region: stand-off this much shorter or longer (m) (&gt;= 0)</input_port>
      <input_port name="max_lateral_m" type="double" default="0.0">viewpoint region: shift along the face up to this (m; 0: none) (&gt;= 0)</input_port>
      <input_port name="max_view_angle_deg" type="double" default="15.0">viewpoint region: largest angle to the face normal (&gt;= 0, &lt;= 60)</input_port>
      <input_port name="max_tries" type="int" default="4">poses of the region that may fail before this fails (per start) (&gt;= 1)</input_port>
      <input_port name="retry_wait_s" type="double" default="0.5">hold still before the next pose (s; doubled per failure, &lt;= 8x) (&gt;= 0)</input_port>
      <output_port name="error_code" type="NavError" default="none">why it failed (NONE on success)</output_port>
    </Action>
    <Action ID="Perceive">
      <input_port name="frame_period_s" type="double" default="0.0">process a frame at most this often (0: every tick) (&gt;= 0)</input_port>
      <input_port name="max_errors" type="int" default="50">FAILURE after this many frames in a row whose SLAM or segmentation raised (&gt;= 1)</input_port>
    </Action>
    <Action ID="SelectTarget">
      <input_port name="order" type="std::string" default="paper">paper | tour</input_port>
      <input_port name="standoff_m" type="double" default="-1.0">stand-off distance; &lt;= 0: the mission's</input_port>
      <input_port name="max_columns" type="int" default="0">inspect at most this many columns (0: all) (&gt;= 0)</input_port>
      <output_port name="target" type="Target">the chosen face</output_port>
    </Action>
    <Action ID="SkipFace">
      <input_port name="target" type="Target">face to give up</input_port>
    </Action>
    <Condition ID="AllColumnsDone">
      <input_port name="min_columns" type="int" default="1">columns that must be mapped (&gt;= 1)</input_port>
      <input_port name="max_columns" type="int" default="0">stop after this many finished columns (0: all) (&gt;= 0)</input_port>
      <input_port name="standoff_m" type="double" default="-1.0">stand-off distance; &lt;= 0: the mission's</input_port>
    </Condition>
    <Condition ID="FaceDone">
      <input_port name="target" type="Target">face to check</input_port>
    </Condition>
    <Condition ID="IsTrackingOk">
      <input_port name="grace_s" type="double" default="1.0">how long tracking may be lost before this fails (&gt;= 0)</input_port>
    </Condition>
  </TreeNodesModel>
</root>
