<root BTCPP_format="4">
  <BehaviorTree ID="Main">
    <Sequence><Inverter><AlwaysSuccess _skipIf="true"/></Inverter><Script code="after := 1"/></Sequence>
  </BehaviorTree>
</root>
