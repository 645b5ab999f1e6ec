<root BTCPP_format="4">
  <BehaviorTree ID="Main">
    <Fallback><AlwaysSuccess _skipIf="true"/><AlwaysSuccess _skipIf="true"/></Fallback>
  </BehaviorTree>
</root>
