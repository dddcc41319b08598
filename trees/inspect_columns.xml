<?xml version="1.0" encoding="UTF-8"?>
<!-- The paper's mission (Meng et al. 2025), the default of `bridge-inspect run`:
     advance until a column is found, then for the current column visit its nearest open face,
     align, capture; when the column is done, go to the unvisited column with the most points;
     when every known column is done, look past the last one for more (beyond the paper).
     Perceive runs once per tick in front of everything (ReactiveSequence); tracking loss and
     navigation failures go through Nav2-style recovery subtrees. -->
<root BTCPP_format="4" main_tree_to_execute="InspectColumns">
  <include path="recoveries.xml"/>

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
                    <SelectTarget name="SelectTarget" order="paper" target="{target}"/>
                    <SubTree ID="InspectFace" name="InspectFace" target="{target}"/>
                  </Sequence>
                </Repeat>
                <AllColumnsDone name="KnownDone"/>
              </Fallback>
              <ExploreForColumns name="LookForMore" step_m="4.0"/>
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
            <NavigateTo name="NavigateTo" target="{target}"/>
            <SubTree ID="NavigationRecovery" name="NavRecovery"/>
          </RecoveryNode>
          <RetryUntilSuccessful name="RealignAndCapture" num_attempts="3">
            <Sequence name="AlignCapture">
              <NavigateTo name="FollowGoal" target="{target}"/>
              <AlignToFace name="AlignToFace" target="{target}"/>
              <CaptureImages name="CaptureImages" target="{target}" count="3"/>
            </Sequence>
          </RetryUntilSuccessful>
        </Sequence>
      </ReactiveSequence>
      <SkipFace name="SkipFace" target="{target}"/>
    </Fallback>
  </BehaviorTree>
</root>
