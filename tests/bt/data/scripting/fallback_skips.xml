<root BTCPP_format="4">
  <BehaviorTree ID="Main">
    <Fallback><AlwaysSuccess _skipIf="true"/><AlwaysFailure/><Script code="last := 1"/></Fallback>
  </BehaviorTree>
</root>
