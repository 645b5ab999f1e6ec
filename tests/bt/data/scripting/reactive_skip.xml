<root BTCPP_format="4">
  <BehaviorTree ID="Main">
    <Sequence><Script code="k := 0"/><ReactiveSequence><Script code="k += 1" _skipIf="k &gt;= 2"/><RetryUntilSuccessful num_attempts="3"><ScriptCondition code="k &gt;= 2"/></RetryUntilSuccessful></ReactiveSequence></Sequence>
  </BehaviorTree>
</root>
