<root BTCPP_format="4">
  <BehaviorTree ID="Main">
    <Sequence><Script code="flag := true; n := 0"/><Script code="n := 5" _skipIf="flag"/><Script code="m := n + 1"/></Sequence>
  </BehaviorTree>
</root>
