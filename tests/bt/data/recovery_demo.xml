<?xml version="1.0" encoding="UTF-8"?>
<!-- A small tree in the shape of staxbt's loop, written with the test doubles. -->
<root BTCPP_format="4" main_tree_to_execute="Search">
  <BehaviorTree ID="Search">
    <Sequence name="search">
      <SetBlackboard output_key="retries" value="1"/>
      <MakeBelief name="perceive" belief="{belief}"/>
      <RankActions name="rank" belief="{belief}" actions="{ranked}"/>
      <SubTree ID="ExecuteWithRecovery" name="execute" plan="{ranked}" budget_ms="2000"/>
    </Sequence>
  </BehaviorTree>

  <BehaviorTree ID="ExecuteWithRecovery">
    <Timeout msec="{budget_ms}">
      <RecoveryNode name="recover" number_of_retries="{@retries}">
        <Scripted name="move" script="F,S"/>
        <Scripted name="reset_arm" script="S"/>
      </RecoveryNode>
    </Timeout>
  </BehaviorTree>

  <TreeNodesModel>
    <Action ID="MakeBelief">
      <output_port name="belief" type="Belief"/>
    </Action>
  </TreeNodesModel>
</root>
