<root BTCPP_format="4">
  <BehaviorTree ID="Main">
    <Sequence><Script code="go := false"/><AlwaysFailure _while="go"/><Script code="after := 1"/></Sequence>
  </BehaviorTree>
</root>
