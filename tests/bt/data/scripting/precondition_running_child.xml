<root BTCPP_format="4">
  <BehaviorTree ID="Main">
    <Sequence><Script code="n := 0"/><Precondition if="n == 0"><RetryUntilSuccessful num_attempts="4"><ScriptCondition code="n += 1; n &gt;= 3"/></RetryUntilSuccessful></Precondition></Sequence>
  </BehaviorTree>
</root>
