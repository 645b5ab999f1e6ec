<root BTCPP_format="4">
  <BehaviorTree ID="Main">
    <Script code="a := 3; b := 'hi'; c := true; d := a + 1; e := 7 / 2; f := a .. b; g := 0x1F | 2; h := -a * 2"/>
  </BehaviorTree>
</root>
