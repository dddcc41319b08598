<?xml version="1.0" encoding="UTF-8"?>
<!-- The laboratory set-up of the paper (Table 6): a 1/3-scale bridge, so every node that uses
     the stand-off gets 1/3 of the full-scale 1.0 m, slower driving, tighter goals. -->
<root BTCPP_format="4" main_tree_to_execute="LabScale">
  <include path="recoveries.xml"/>

  <BehaviorTree ID="LabScale">
    <ReactiveSequence name="Mission">
      <Perceive name="Perceive"/>
      <RecoveryNode name="TrackingGuard" number_of_retries="6">
        <IsTrackingOk name="IsTrackingOk"/>
        <SubTree ID="TrackingRecovery" name="RecoverTracking"/>
      </RecoveryNode>
      <Sequence name="Inspect">
        <AdvanceUntilColumnFound name="FindFirstColumn" speed_mps="0.08" max_distance_m="0.7" stop_distance_m="0.35"/>
        <Fallback name="UntilDone">
          <Repeat name="Campaign" num_cycles="-1">
            <Sequence name="InspectAndExplore">
              <Fallback name="KnownColumns">
                <Repeat name="EachFace" num_cycles="-1">
                  <Sequence name="NextFace">
                    <Inverter name="NotDone">
                      <AllColumnsDone name="AllDone" standoff_m="0.35"/>
                    </Inverter>
                    <SelectTarget name="SelectTarget" order="paper" standoff_m="0.35" target="{target}"/>
                    <SubTree ID="InspectFace" name="InspectFace" target="{target}"/>
                  </Sequence>
                </Repeat>
                <AllColumnsDone name="KnownDone" standoff_m="0.35"/>
              </Fallback>
              <ExploreForColumns name="LookForMore" step_m="1.5"/>
            </Sequence>
          </Repeat>
          <AllColumnsDone name="Finished" standoff_m="0.35"/>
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
            <NavigateTo name="NavigateTo" target="{target}" standoff_m="0.35" xy_tol_m="0.05"/>
            <SubTree ID="NavigationRecovery" name="NavRecovery"/>
          </RecoveryNode>
          <RetryUntilSuccessful name="RealignAndCapture" num_attempts="3">
            <Sequence name="AlignCapture">
              <NavigateTo name="FollowGoal" target="{target}" standoff_m="0.35" xy_tol_m="0.05"/>
              <AlignToFace name="AlignToFace" target="{target}" standoff_m="0.35" max_offset_m="0.15"/>
              <CaptureImages name="CaptureImages" target="{target}" count="3" standoff_m="0.35" distance_tol_m="0.12"/>
            </Sequence>
          </RetryUntilSuccessful>
        </Sequence>
      </ReactiveSequence>
      <SkipFace name="SkipFace" target="{target}"/>
    </Fallback>
  </BehaviorTree>
</root>
