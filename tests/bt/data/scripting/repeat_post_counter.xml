<root BTCPP_format="4">
  <BehaviorTree ID="Main">
    <Sequence><Script code="c := 0"/><Repeat num_cycles="3"><AlwaysSuccess _post="c += 1"/></Repeat></Sequence>
  </BehaviorTree>
</root>
