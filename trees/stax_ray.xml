<?xml version="1.0" encoding="UTF-8"?>
<!--
  The mechanical-search loop of the paper (DARSS), with the recoveries of DESIGN.md §3.
  darss:enabling=1,seen=1: where no move the arm can make reduces anything, one that makes such
  a move possible comes first (Eq. 2 leaves that tie to chance: README, "Policies"), and a move
  loses the seen target's pixels it may hide (P' counts only the hidden ones).
  Blackboard inputs set by `python -m staxbt.run`: {horizon} (H), {threshold} (V), {steps} = 0.
-->
<root BTCPP_format="4" main_tree_to_execute="StaxRay">

  <BehaviorTree ID="StaxRay">
    <Fallback name="trial: search, then judge">
      <Sequence name="search">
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
        <SelectAction name="rank" policy="darss:enabling=1,seen=1" belief="{belief}" ranked="{ranked}"
                      decision_s="{decision_s}"/>
        <Sequence name="nothing to rank: look again">
          <Perceive name="look before ranking again" belief="{belief}"/>
          <SelectAction name="rank again" policy="darss:enabling=1,seen=1" belief="{belief}" ranked="{ranked}"
                        decision_s="{decision_s}"/>
        </Sequence>
        <FailTrial reason="no action to rank, twice" failure="{failure}"/>
      </Fallback>
      <Fallback name="act, or give up">
        <RecoveryNode name="first feasible action" number_of_retries="1000">
          <Sequence name="take the next ranked action">
            <NextFeasibleAction ranked="{ranked}" action="{action}"/>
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
