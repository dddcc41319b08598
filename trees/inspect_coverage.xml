<?xml version="1.0" encoding="UTF-8"?>
<!-- Full-coverage mission: the paper's mission (trees/inspect_columns.xml: advance until a column
     is found, visit the faces column by column, look past the last column for more), but each
     face is imaged by planned views instead of from its one goal: PlanFaceViews tiles the face
     at 2 mm/px (its bottom metre at 1 mm/px) with stand-offs, lateral offsets and, with a tilt
     head, camera tilts (with a camera lift, camera heights); each view is driven to with the
     camera level, the camera is tilted (and lifted),
     one full-resolution image is taken, and the camera is levelled again. What the optics or
     the grid cannot reach is reported by the plan (summary.json view_plans), never hidden. -->
<root BTCPP_format="4" main_tree_to_execute="InspectCoverage">
  <include path="recoveries.xml"/>

  <BehaviorTree ID="InspectCoverage">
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
                    <SubTree ID="CoverFace" name="CoverFace" target="{target}"/>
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

  <!-- One face: plan its views, then for each view level the camera, drive there (with
       recoveries), tilt, take one image, level again; a view that cannot be reached or imaged
       is counted as missed and the next one follows. After each view, taken or missed,
       MeasureFace moves the face to where the inspection camera's depth sees it (plane, ends,
       top) and re-plans the views left when it was off: a missed view's part is re-planned.
       FinishFaceViews marks the face done with the views it got (skipped when it got none). -->
  <BehaviorTree ID="CoverFace">
    <Fallback name="FaceOrSkip">
      <ReactiveSequence name="WhileOpen">
        <Inverter name="FaceOpen">
          <FaceDone name="FaceDone" target="{target}"/>
        </Inverter>
        <Sequence name="Acquire">
          <PlanFaceViews name="PlanFaceViews" target="{target}" views="{views}"/>
          <Fallback name="ViewsThenFinish">
            <Repeat name="EachView" num_cycles="-1">
              <Sequence name="OneView">
                <NextView name="NextView" views="{views}" goal="{goal}" tilt="{tilt}" lift="{lift}"/>
                <Fallback name="ViewOrMiss">
                  <Sequence name="TakeView">
                    <TiltCamera name="LevelToDrive" tilt="0.0"/>
                    <RecoveryNode name="DriveWithRecovery" number_of_retries="2">
                      <NavigateToPose name="NavigateToView" goal="{goal}" error_code="{nav_error}"/>
                      <SubTree ID="NavigationRecovery" name="NavRecovery" error_code="{nav_error}"/>
                    </RecoveryNode>
                    <TiltCamera name="TiltToView" tilt="{tilt}" lift="{lift}"/>
                    <CaptureViewImage name="CaptureView" target="{target}" views="{views}"/>
                    <MeasureFace name="MeasureTaken" views="{views}"/>
                    <TiltCamera name="Level" tilt="0.0"/>
                  </Sequence>
                  <Sequence name="Miss">
                    <MeasureFace name="MeasureMissed" views="{views}"/>
                    <SkipView name="MissView" views="{views}"/>
                  </Sequence>
                </Fallback>
              </Sequence>
            </Repeat>
            <FinishFaceViews name="FinishFace" views="{views}"/>
          </Fallback>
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
    <Action ID="CaptureViewImage">
      <input_port name="target" type="Target">face being photographed</input_port>
      <input_port name="count" type="int" default="1">images of the view (&gt;= 1)</input_port>
      <input_port name="standoff_m" type="double" default="-1.0">stand-off distance; &lt;= 0: the mission's</input_port>
      <input_port name="settle_s" type="double" default="0.3">wait this long after stopping (&gt;= 0)</input_port>
      <input_port name="max_retakes" type="int" default="5">failed images before giving up (re-align) (&gt;= 0)</input_port>
      <input_port name="min_sharpness" type="double" default="30.0">variance of the Laplacian (&gt;= 0)</input_port>
      <input_port name="distance_tol_m" type="double" default="0.2">allowed error of the camera-to-face distance (&gt; 0)</input_port>
      <input_port name="max_view_angle_deg" type="double" default="20.0">largest angle to the face normal (&gt; 0, &lt;= 90)</input_port>
      <input_port name="min_column_share" type="double" default="0.3">smallest share of column pixels (&gt;= 0, &lt;= 1)</input_port>
      <input_port name="timeout_s" type="double" default="20.0">give up when no good image came in this long (&gt; 0)</input_port>
      <input_port name="reaim_deg" type="double" default="1.0">yaw step when an image repeats a stored one (0: none) (&gt;= 0, &lt;= 10)</input_port>
      <input_port name="stream" type="std::string" default="inspection">inspection (full resolution, where there is one) | frame</input_port>
      <input_port name="on_the_turn" type="bool" default="false">images after the first on consecutive frames of a slow turn</input_port>
      <input_port name="views" type="FaceViews">the face's plan (NextView set the current view)</input_port>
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
    <Action ID="FinishFaceViews">
      <input_port name="views" type="FaceViews">the face's plan</input_port>
    </Action>
    <Action ID="MeasureFace">
      <input_port name="views" type="FaceViews">the face's plan</input_port>
    </Action>
    <Action ID="NavigateToPose">
      <input_port name="goal" type="tuple">base pose (x, y, yaw)</input_port>
      <input_port name="xy_tol_m" type="double" default="-1.0">position tolerance; &lt;= 0: the mission's</input_port>
      <input_port name="yaw_tol_rad" type="double" default="-1.0">heading tolerance; &lt;= 0: the mission's</input_port>
      <input_port name="timeout_s" type="double" default="120.0">give up after this long (&gt; 0)</input_port>
      <output_port name="error_code" type="NavError" default="none">why it failed (NONE on success)</output_port>
    </Action>
    <Action ID="NextView">
      <input_port name="views" type="FaceViews">the face's plan (PlanFaceViews)</input_port>
      <output_port name="goal" type="tuple">base pose of the view (x, y, yaw)</output_port>
      <output_port name="tilt" type="double">camera tilt of the view (rad)</output_port>
      <output_port name="lift" type="double">camera lift of the view (m above the mount; 0 without one)</output_port>
    </Action>
    <Action ID="Perceive">
      <input_port name="frame_period_s" type="double" default="0.0">process a frame at most this often (0: every tick) (&gt;= 0)</input_port>
      <input_port name="max_errors" type="int" default="50">FAILURE after this many frames in a row whose SLAM or segmentation raised (&gt;= 1)</input_port>
    </Action>
    <Action ID="PlanFaceViews">
      <input_port name="target" type="Target">face to plan</input_port>
      <input_port name="face_height_m" type="double" default="0.0">face height (m; 0: the top of the column's points) (&gt;= 0)</input_port>
      <input_port name="standoff_min_m" type="double" default="0.4">closest camera-to-face distance (m) (&gt; 0)</input_port>
      <input_port name="standoff_max_m" type="double" default="2.0">farthest camera-to-face distance (m) (&gt; 0)</input_port>
      <input_port name="standoff_step_m" type="double" default="0.1">stand-off spacing of the candidates (m) (&gt; 0)</input_port>
      <input_port name="lateral_step_m" type="double" default="0.25">lateral spacing of the candidates (m) (&gt; 0)</input_port>
      <input_port name="tilt_step_deg" type="double" default="5.0">tilt spacing of the candidates (&gt; 0)</input_port>
      <input_port name="target_gsd_mm" type="double" default="2.0">coarsest ground sampling distance that counts (&gt; 0)</input_port>
      <input_port name="fine_gsd_mm" type="double" default="1.0">GSD asked of the bottom band (&gt; 0)</input_port>
      <input_port name="max_view_angle_deg" type="double" default="60.0">steepest view that counts (&gt; 0, &lt;= 90)</input_port>
      <input_port name="overlap" type="double" default="0.2">share of neighbouring images that overlaps (&gt;= 0, &lt;= 0.9)</input_port>
      <input_port name="max_views" type="int" default="12">views per face at most (&gt;= 1)</input_port>
      <output_port name="views" type="FaceViews">the face's plan</output_port>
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
    <Action ID="SkipView">
      <input_port name="views" type="FaceViews">the face's plan</input_port>
    </Action>
    <Action ID="TiltCamera">
      <input_port name="tilt" type="double" default="0.0">tilt head angle (rad, positive looks up; 0: level)</input_port>
      <input_port name="lift" type="double" default="-1.0">camera lift position (m above its mount; &lt; 0: leave it)</input_port>
      <input_port name="timeout_s" type="double" default="10.0">give up after this long (&gt; 0)</input_port>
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
