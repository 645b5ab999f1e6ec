<root BTCPP_format="4">
  <BehaviorTree ID="Main">
    <Sequence><Script code="x := 2"/><AlwaysFailure _successIf="x == 2"/><AlwaysSuccess _failureIf="x &gt; 5"/><Script code="reached := 1"/></Sequence>
  </BehaviorTree>
</root>
