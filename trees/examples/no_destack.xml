<?xml version="1.0" encoding="UTF-8"?>
<!--
  trees/stax_ray.xml with one task change made by scripts alone: no destacking. The flag
  {allow_destack} is set by the first Script; a ranked destack action is then refused by a
  ScriptCondition, whose _onFailure says why, and the RecoveryNode moves on to the next one.
  Set allow_destack := true to get the paper's behaviour back.
-->
<root BTCPP_format="4" main_tree_to_execute="StaxRay">

  <BehaviorTree ID="StaxRay">
    <Fallback name="trial: search, then judge">
      <Sequence name="search">
        <Script name="task switches" code="allow_destack := false"/>
        <Perceive name="first look" belief="{belief}"/>
        <Repeat name="one step at a time" num_cycles="-1">
          <Sequence name="step while the target is hidden">
            <Inverter name="target still hidden">
              <TargetVisible belief="{belief}" threshold="{threshold}"/>
            </Inverter>
            <WithinHorizon steps="{steps}" horizon="{horizon}" failure="{failure}"/>
            <SubTree ID="Step" _autoremap="true"/>
          </Sequence>
        </Repeat>
      </Sequence>
      <TargetVisible name="judge" belief="{belief}" threshold="{threshold}"/>
    </Fallback>
  </BehaviorTree>

  <!-- Rank, execute the first feasible action, count it, look again. -->
  <BehaviorTree ID="Step">
    <Sequence name="step">
      <!-- A noisy frame can leave nothing to rank: look once more before giving up. -->
      <Fallback name="rank, or look once more">
        <SelectAction name="rank" policy="darss" belief="{belief}" ranked="{ranked}"
                      decision_s="{decision_s}"/>
        <Sequence name="nothing to rank: look again">
          <Perceive name="look before ranking again" belief="{belief}"/>
          <SelectAction name="rank again" policy="darss" belief="{belief}" ranked="{ranked}"
                        decision_s="{decision_s}"/>
        </Sequence>
        <FailTrial reason="no action to rank, twice" failure="{failure}"/>
      </Fallback>
      <Fallback name="act, or give up">
        <RecoveryNode name="first feasible action" number_of_retries="1000">
          <Sequence name="take the next ranked action">
            <NextFeasibleAction ranked="{ranked}" action="{action}" kind="{action_kind}"/>
            <ScriptCondition name="destacking allowed?"
                             code="allow_destack || action_kind != 'destack'"
                             _onFailure="error := 'destacking is switched off'"/>
            <SubTree ID="ExecuteWithRecovery" _autoremap="true"/>
          </Sequence>
          <MarkActionInfeasible action="{action}" error="{error}" infeasible="{infeasible}"/>
        </RecoveryNode>
        <Sequence name="no feasible action left">
          <Perceive name="look once more" belief="{belief}"/>
          <FailTrial reason="no feasible action left" failure="{failure}"/>
        </Sequence>
      </Fallback>
      <CountStep steps="{steps}"/>
      <Perceive name="look again" belief="{belief}"/>
    </Sequence>
  </BehaviorTree>

  <!-- A kinematic failure: reset the arm and retry the same action once. -->
  <BehaviorTree ID="ExecuteWithRecovery">
    <RecoveryNode name="kinematic failure: reset arm, retry" number_of_retries="1">
      <Sequence name="plan and execute">
        <PlanMotion action="{action}" motion="{motion}" error="{error}"/>
        <ExecuteMotion motion="{motion}" outcome="{outcome}" error="{error}"/>
      </Sequence>
      <Sequence name="only after a kinematic failure">
        <IsKinematicFailure error="{error}"/>
        <ResetArm/>
      </Sequence>
    </RecoveryNode>
  </BehaviorTree>

</root>
