<root BTCPP_format="4">
  <BehaviorTree ID="Main">
    <Fallback><AlwaysSuccess _failureIf="true" _successIf="true"/><Script code="second := 1"/></Fallback>
  </BehaviorTree>
</root>
