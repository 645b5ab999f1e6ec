<root BTCPP_format="4">
  <BehaviorTree ID="Main">
    <Sequence><Script code="n := 0; halted := 0"/><ReactiveSequence><ScriptCondition code="n &lt; 3"/><RetryUntilSuccessful num_attempts="-1" _onHalted="halted += 1"><ScriptCondition code="n += 1; false"/></RetryUntilSuccessful></ReactiveSequence></Sequence>
  </BehaviorTree>
</root>
