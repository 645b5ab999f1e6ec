<root BTCPP_format="4">
  <BehaviorTree ID="Main">
    <Sequence><Script code="n := 0"/><AlwaysFailure _successIf="true" _onSuccess="n := 7"/></Sequence>
  </BehaviorTree>
</root>
