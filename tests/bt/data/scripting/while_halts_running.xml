<root BTCPP_format="4">
  <BehaviorTree ID="Main">
    <Sequence><Script code="n := 0; halted := 0"/><RetryUntilSuccessful num_attempts="10" _while="n &lt; 3" _onHalted="halted := 1"><ScriptCondition code="n += 1; false"/></RetryUntilSuccessful></Sequence>
  </BehaviorTree>
</root>
