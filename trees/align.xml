<?xml version="1.0" encoding="UTF-8"?>
<!-- Alignment at a face goal, shared by the mission trees (included with
     <include path="align.xml"/>, used as <SubTree ID="AlignToFace" target="{target}"/>):
     look at the face centre, correct the stand-off with depth, wait until the map has digested
     the view from here (a map update since arrival, the boxes near the face quiet for half a
     second, the face's width measured), look again (the map may have moved the goal), and
     check where the face is centred along it. A failure leaves its code in {align_error}:
     NOT_ALIGNED (too far from the goal, out of time), NO_GOAL (the column left the map) or
     GOAL_SHIFTED (the goal moved along the face: drive there again). A tree that needs other
     numbers (trees/lab_scale.xml) composes the same leaves itself. -->
<root BTCPP_format="4">
  <BehaviorTree ID="AlignToFace">
    <Sequence name="Align">
      <TurnToFace name="TurnToFace" target="{target}" max_w_radps="1.0" error_code="{align_error}"/>
      <CorrectStandoff name="CorrectStandoff" target="{target}" error_code="{align_error}"/>
      <WaitForMapSettled name="WaitForMapSettled" target="{target}" settle_s="0.5" error_code="{align_error}"/>
      <TurnToFace name="TurnAgain" target="{target}" max_w_radps="1.0" error_code="{align_error}"/>
      <CorrectLateral name="CorrectLateral" target="{target}" error_code="{align_error}"/>
    </Sequence>
  </BehaviorTree>

  <!-- Groot2 node model of the custom nodes used here: regenerate it (docs/trees.md), do not edit -->
  <TreeNodesModel>
    <Action ID="CorrectLateral">
      <input_port name="target" type="Target">face to line up with</input_port>
      <input_port name="standoff_m" type="double" default="-1.0">stand-off distance; &lt;= 0: the mission's</input_port>
      <input_port name="lateral_tol_m" type="double" default="0.1">face-centre offset along the face accepted (&gt; 0)</input_port>
      <input_port name="max_lateral_adjust_m" type="double" default="0.5">largest goal shift along the face (0: none) (&gt;= 0)</input_port>
      <input_port name="max_lateral_corrections" type="int" default="1">goal shifts along the face per face (&gt;= 0)</input_port>
      <output_port name="error_code" type="NavError" default="none">why it failed (NONE otherwise)</output_port>
    </Action>
    <Action ID="CorrectStandoff">
      <input_port name="target" type="Target">face to line up with</input_port>
      <input_port name="standoff_m" type="double" default="-1.0">stand-off distance; &lt;= 0: the mission's</input_port>
      <input_port name="depth_tol_m" type="double" default="0.04">stand-off error accepted by the depth check (&gt; 0)</input_port>
      <input_port name="max_depth_adjust_m" type="double" default="0.4">longest straight correction (0: none) (&gt;= 0)</input_port>
      <input_port name="timeout_s" type="double" default="20.0">give up after this long (&gt; 0)</input_port>
      <output_port name="error_code" type="NavError" default="none">why it failed (NONE otherwise)</output_port>
    </Action>
    <Action ID="TurnToFace">
      <input_port name="target" type="Target">face to line up with</input_port>
      <input_port name="standoff_m" type="double" default="-1.0">stand-off distance; &lt;= 0: the mission's</input_port>
      <input_port name="yaw_tol_rad" type="double" default="0.04">heading tolerance (&gt; 0)</input_port>
      <input_port name="max_w_radps" type="double" default="0.5">turning speed limit (&gt; 0)</input_port>
      <input_port name="max_offset_m" type="double" default="0.3">largest distance from the goal to accept (&gt;= 0)</input_port>
      <input_port name="timeout_s" type="double" default="20.0">give up after this long (&gt; 0)</input_port>
      <output_port name="error_code" type="NavError" default="none">why it failed (NONE otherwise)</output_port>
    </Action>
    <Action ID="WaitForMapSettled">
      <input_port name="target" type="Target">face to line up with</input_port>
      <input_port name="standoff_m" type="double" default="-1.0">stand-off distance; &lt;= 0: the mission's</input_port>
      <input_port name="settle_s" type="double" default="0.5">the map must be unchanged this long (0: no wait) (&gt;= 0)</input_port>
      <input_port name="max_settle_s" type="double" default="6.0">longest wait for the map to settle (&gt;= 0)</input_port>
      <output_port name="error_code" type="NavError" default="none">why it failed (NONE otherwise)</output_port>
    </Action>
  </TreeNodesModel>
</root>
