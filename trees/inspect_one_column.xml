<?xml version="1.0" encoding="UTF-8"?>
<!-- Inspect the first column found (the one with the most points) and stop: the four faces,
     each navigated to, aligned, photographed. The paper's Table 5 "1 column" case. -->
<root BTCPP_format="4" main_tree_to_execute="InspectOneColumn">
  <include path="recoveries.xml"/>

  <BehaviorTree ID="InspectOneColumn">
    <ReactiveSequence name="Mission">
      <Perceive name="Perceive"/>
      <RecoveryNode name="TrackingGuard" number_of_retries="6">
        <IsTrackingOk name="IsTrackingOk"/>
        <SubTree ID="TrackingRecovery" name="RecoverTracking"/>
      </RecoveryNode>
      <Sequence name="Inspect">
        <AdvanceUntilColumnFound name="FindFirstColumn" speed_mps="0.15" max_distance_m="2.0" search_sweep_deg="90"/>
        <Fallback name="UntilDone">
          <Repeat name="EachFace" num_cycles="-1">
            <Sequence name="NextFace">
              <Inverter name="NotDone">
                <AllColumnsDone name="AllDone" max_columns="1"/>
              </Inverter>
              <SelectTarget name="SelectTarget" order="paper" max_columns="1" target="{target}"/>
              <SubTree ID="InspectFace" name="InspectFace" target="{target}"/>
            </Sequence>
          </Repeat>
          <AllColumnsDone name="Finished" max_columns="1"/>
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
